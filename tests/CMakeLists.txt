# Tests mirror the source tree: tests/<module>/<unit>_test.cc, one binary per file,
# each registered with CTest under "<module>.<unit>". Shared helpers in tests/testing/.
add_library(dq_testing STATIC testing/testing.cc testing/episodes.cc)
target_include_directories(dq_testing PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(dq_testing PUBLIC GTest::gtest dq_core dq_episode)
target_compile_definitions(dq_testing PUBLIC DQ_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# dq_add_test(<module> <unit> LIBS <targets...> [LABELS <labels...>] [TIMEOUT s])
function(dq_add_test module unit)
  cmake_parse_arguments(T "" "TIMEOUT" "LIBS;LABELS" ${ARGN})
  set(target test_${module}_${unit})
  add_executable(${target} ${CMAKE_CURRENT_SOURCE_DIR}/${unit}_test.cc)
  target_link_libraries(${target} PRIVATE dq_testing GTest::gtest_main ${T_LIBS})
  add_test(NAME ${module}.${unit} COMMAND ${target})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 300)
  endif()
  set_tests_properties(${module}.${unit} PROPERTIES TIMEOUT ${T_TIMEOUT} LABELS "${module};${T_LABELS}"
                       ENVIRONMENT "DQ_PROGRESS_INTERVAL=0;DQ_THREADS=2")
endfunction()

foreach(m core tensor autograd nn optim quant perception policy sim hw calib data_formats trainers deploy cli exports view)
  add_subdirectory(${m})
endforeach()

# scripts/table1_stats.py (Wilson, Newcombe, Fisher, Holm) against independently known values.
add_test(NAME scripts.table1_stats COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/scripts/table1_stats_test.py)
set_tests_properties(scripts.table1_stats PROPERTIES LABELS scripts TIMEOUT 120)

# scripts/function_lengths.py against C++ whose function lengths are known; then the report on
# the library and app code (warn-only: it lists the functions over 150 lines and passes).
add_test(NAME scripts.function_lengths COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/scripts/function_lengths_test.py)
set_tests_properties(scripts.function_lengths PROPERTIES LABELS scripts TIMEOUT 60)
add_test(NAME structure.function_lengths COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/function_lengths.py --limit 150 --top 15)
set_tests_properties(structure.function_lengths PROPERTIES LABELS structure TIMEOUT 60)
