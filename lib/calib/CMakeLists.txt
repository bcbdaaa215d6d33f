# dq_calib: camera extrinsics from ChArUco views — capture (sim cell), detection (OpenCV aruco),
# hand-eye initialisation (calib3d) and one joint Ceres refinement (SuiteSparse), the calibration
# folder and its report. No PCL: the merged-cloud ICP is dq's own (internal/icp.h says why).
find_package(OpenCV QUIET COMPONENTS core imgproc imgcodecs calib3d aruco)
dq_require(OpenCV_FOUND "libopencv-dev libopencv-contrib-dev (aruco)")
file(GLOB DQ_CALIB_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc ${CMAKE_CURRENT_SOURCE_DIR}/internal/*.cc)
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
