# dq_calib: camera extrinsics from ChArUco views — capture (sim cell), detection (OpenCV aruco),
# hand-eye initialisation (calib3d) and one joint Ceres refinement (SuiteSparse), the calibration
# folder and its report. PCL (the merged-cloud ICP check) is confined to internal/icp.cc.
find_package(OpenCV QUIET COMPONENTS core imgproc imgcodecs calib3d aruco)
dq_require(OpenCV_FOUND "libopencv-dev libopencv-contrib-dev (aruco)")
file(GLOB DQ_CALIB_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc ${CMAKE_CURRENT_SOURCE_DIR}/internal/*.cc)
add_library(dq_calib ${DQ_CALIB_SOURCES})
target_include_directories(dq_calib PUBLIC ${PROJECT_SOURCE_DIR}/lib ${PROJECT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
target_link_libraries(dq_calib PUBLIC dq_core dq_episode dq_sim Eigen3::Eigen opencv_core opencv_imgproc opencv_imgcodecs
                      PRIVATE opencv_calib3d opencv_aruco Ceres::ceres)
find_package(PCL 1.12 QUIET COMPONENTS common filters registration kdtree search)
dq_require(PCL_FOUND libpcl-dev)
target_link_libraries(dq_calib PRIVATE ${PCL_LIBRARIES})
target_include_directories(dq_calib PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(dq_calib PRIVATE ${PCL_DEFINITIONS})
# As in lib/perception: PCL's Debian build uses the baseline ISA; its templates must be compiled the same.
set_source_files_properties(internal/icp.cc PROPERTIES COMPILE_OPTIONS "-march=x86-64;-mtune=generic;-Wno-array-bounds")
