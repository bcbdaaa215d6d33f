set_source_files_properties(${DQ_VERSION_CC} PROPERTIES GENERATED TRUE)
add_library(dq_core
  error.cc log.cc progress.cc parallel.cc process_pool.cc comm.cc hash.cc provenance.cc fs.cc geometry.cc config.cc run_seal.cc
  ${DQ_VERSION_CC})
add_dependencies(dq_core dq_version_gen)
target_include_directories(dq_core PUBLIC ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(dq_core PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt Threads::Threads
                              PRIVATE ZLIB::ZLIB OpenSSL::Crypto yaml-cpp MPI::MPI_CXX)
