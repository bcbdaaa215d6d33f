add_library(dq_core
  error.cc log.cc progress.cc parallel.cc hash.cc provenance.cc fs.cc
  ${CMAKE_BINARY_DIR}/generated/version.cc)
target_include_directories(dq_core PUBLIC ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(dq_core PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt Threads::Threads
                              PRIVATE ZLIB::ZLIB)
