# dq_exports: dq's data in the formats the field's own tools open — browser-playable videos
# (H.264 / AV1 MP4), PLY clouds, and dataset exports: zarr (Blosc), robomimic HDF5 (libhdf5's C
# API, the serial build h5py uses), MCAP, LeRobot (our own parquet writer).
# docs/commands.md "Exports for other tools".
file(GLOB DQ_EXPORTS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc ${CMAKE_CURRENT_SOURCE_DIR}/internal/*.cc)
add_library(dq_exports ${DQ_EXPORTS_SOURCES})
target_include_directories(dq_exports PUBLIC ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(dq_exports PUBLIC dq_core dq_episode dq_perception ${OpenCV_LIBS}
                      PRIVATE dq::blosc dq::hdf5 ZLIB::ZLIB)
