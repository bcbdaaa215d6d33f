# dq_calib: camera extrinsics from ChArUco views — capture (sim cell), detection (OpenCV aruco),
# hand-eye initialisation (calib3d) and one joint Ceres refinement (SuiteSparse), the calibration
# folder and its report. PCL (the merged-cloud ICP check) is confined to internal/icp.cc.
find_package(OpenCV QUIET COMPONENTS core imgproc imgcodecs calib3d aruco)
dq_require(OpenCV_FOUND "libopencv-dev libopencv-contrib-dev (aruco)")
file(GLOB DQ_CALIB_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc ${CMAKE_CURRENT_SOURCE_DIR}/internal/*.cc)
list(REMOVE_ITEM DQ_CALIB_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/internal/icp.cc)
add_library(dq_calib ${DQ_CALIB_SOURCES})
target_include_directories(dq_calib PUBLIC ${PROJECT_SOURCE_DIR}/lib ${PROJECT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
target_link_libraries(dq_calib PUBLIC dq_core dq_episode dq_sim Eigen3::Eigen opencv_core opencv_imgproc opencv_imgcodecs
                      PRIVATE opencv_calib3d opencv_aruco)
# Ceres: the shared library, not the static archive that Debian's Ceres::ceres target imports. The
# archive's objects are built at the baseline ISA and define Eigen's out-of-line helpers (e.g.
# Eigen::internal::aligned_malloc without 32-byte alignment); statically linked they win the link
# over dq's -march=native copies and AVX code elsewhere in the binary then crashes on misaligned
# buffers (seen in the trainers' JacobiSVD). libceres.so exports no Eigen symbols.
find_library(DQ_CERES_SHARED NAMES libceres.so.2.1.0 libceres.so.3 libceres.so NO_CACHE)
if(NOT DQ_CERES_SHARED)
  message(FATAL_ERROR "dq: libceres.so not found (install the Debian package 'libceres-dev')")
endif()
get_target_property(DQ_CERES_INCLUDES Ceres::ceres INTERFACE_INCLUDE_DIRECTORIES)
target_include_directories(dq_calib PRIVATE ${DQ_CERES_INCLUDES})
target_link_libraries(dq_calib PRIVATE ${DQ_CERES_SHARED} glog::glog)
# The ICP (PCL templates) lives in its own shared library, compiled at the baseline ISA like PCL's
# Debian build, with hidden symbols: its Eigen template instantiations (baseline ISA) must not merge
# with the -march=native ones of the rest of dq at link time (that crashed Eigen's JacobiSVD in the
# trainers when dq_calib was first linked into the dq binary). Only dq::calib::internal::icp is exported.
find_package(PCL 1.12 QUIET COMPONENTS common filters registration kdtree search)
dq_require(PCL_FOUND libpcl-dev)
add_library(dq_calib_icp SHARED internal/icp.cc)
target_include_directories(dq_calib_icp PRIVATE ${PROJECT_SOURCE_DIR}/lib ${PCL_INCLUDE_DIRS})
target_compile_definitions(dq_calib_icp PRIVATE ${PCL_DEFINITIONS} DQ_CALIB_ICP_BUILD)
target_link_libraries(dq_calib_icp PRIVATE ${PCL_LIBRARIES})
set_target_properties(dq_calib_icp PROPERTIES CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
target_compile_options(dq_calib_icp PRIVATE -march=x86-64 -mtune=generic -Wno-array-bounds)
target_link_options(dq_calib_icp PRIVATE -Wl,-Bsymbolic)
target_link_libraries(dq_calib PRIVATE dq_calib_icp)
install(TARGETS dq_calib_icp LIBRARY DESTINATION lib)
