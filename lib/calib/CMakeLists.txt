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
