# The on-disk formats every stage shares: episode (EPISODE.md), npy, and their tools.
add_library(dq_episode npy.cc)
target_include_directories(dq_episode PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dq_episode PUBLIC dq_core)
