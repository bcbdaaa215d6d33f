# The on-disk formats every stage shares: episodes (EPISODE.md), npy, safetensors, ...
# Every .cc here is part of dq_episode.
file(GLOB DQ_FORMAT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/internal/*.cc)
add_library(dq_episode ${DQ_FORMAT_SOURCES})
target_include_directories(dq_episode PUBLIC ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(dq_episode PUBLIC dq_core ${OpenCV_LIBS} PRIVATE PNG::PNG ZLIB::ZLIB)
target_include_directories(dq_episode PUBLIC ${OpenCV_INCLUDE_DIRS})
