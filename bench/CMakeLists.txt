# Benchmarks (Google Benchmark), one binary per module: bench/<module>_bench.cc -> dq_bench_<module>.
# Run e.g. ./build/bench/dq_bench_episode ; figures are reported in issue notes, never asserted.
set(DQ_BENCH_LIBS dq_core dq_episode dq_tensor dq_autograd dq_nn dq_optim dq_quant dq_perception dq_policy dq_sim dq_hw
    dq_trainers dq_deploy)
file(GLOB _benches CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cc)
foreach(src ${_benches})
  get_filename_component(n ${src} NAME_WE)
  string(REGEX REPLACE "_bench$" "" m ${n})
  add_executable(dq_bench_${m} ${src})
  target_include_directories(dq_bench_${m} PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/lib)
  target_link_libraries(dq_bench_${m} PRIVATE benchmark::benchmark ${DQ_BENCH_LIBS} dq_testing)
endforeach()
