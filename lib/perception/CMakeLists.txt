# dq_perception: RGB-D frames -> point clouds in the robot base frame -> workspace crop ->
# voxels with features, and the voxel cache kept as derived episode data.
# PCL (heavy templates) is confined to internal/pcl_voxel.cc, used only for comparison.
add_library(dq_perception cloud.cc voxel.cc cache.cc internal/pcl_voxel.cc)
target_include_directories(dq_perception PUBLIC ${PROJECT_SOURCE_DIR}/lib ${PROJECT_SOURCE_DIR})
target_link_libraries(dq_perception PUBLIC dq_core dq_episode Eigen3::Eigen ${OpenCV_LIBS}
                      PRIVATE ${PCL_LIBRARIES})
target_include_directories(dq_perception PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(dq_perception PRIVATE ${PCL_DEFINITIONS})
# PCL's Debian build uses the baseline ISA; compiling its templates with -march=native changes
# Eigen's alignment and breaks the ABI (crashes in VoxelGrid). Keep this unit at the baseline.
set_source_files_properties(internal/pcl_voxel.cc PROPERTIES COMPILE_OPTIONS "-march=x86-64;-mtune=generic")
