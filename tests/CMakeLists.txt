# Tests mirror the source tree: tests/<module>/<unit>_test.cc, one binary per file,
# each registered with CTest under "<module>.<unit>". Shared helpers in tests/testing/.
# The browser, XR-client and static-server helpers are compiled here once: Boost.Beast is the
# heaviest header set in the suite and stays out of the tests that use them.
add_library(dq_testing STATIC testing/testing.cc testing/episodes.cc testing/browser.cc testing/xr_client.cc
                              testing/static_server.cc)
target_include_directories(dq_testing PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(dq_testing PUBLIC GTest::gtest dq_core dq_episode PRIVATE Boost::headers Threads::Threads)
target_compile_definitions(dq_testing PUBLIC DQ_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# Test code is compiled at -O1 (the libraries under test keep -O3): the suite's compile time is
# mostly template instantiation and optimisation of test bodies, and tests run library code.
# With the shared precompiled header below this halves the time to build the tests.
option(DQ_TEST_PCH "Precompile the tests' common headers once (tests/testing/pch.h)" ON)
target_compile_options(dq_testing PUBLIC $<$<CONFIG:Release>:-O1> -Winvalid-pch)
if(DQ_TEST_PCH)
  # The header is built by an executable target: tests are position-independent executables
  # (-fPIE) and a PCH built for a library (-fPIC) would be refused by every test.
  add_executable(dq_testing_pch testing/pch_main.cc)
  target_link_libraries(dq_testing_pch PRIVATE dq_testing GTest::gtest_main)
  target_precompile_headers(dq_testing_pch PRIVATE testing/pch.h)
  add_test(NAME testing.pch COMMAND dq_testing_pch)
  set_tests_properties(testing.pch PROPERTIES LABELS testing TIMEOUT 60)
endif()

# dq_add_test(<module> <unit> LIBS <targets...> [LABELS <labels...>] [TIMEOUT s] [COST s])
# COST: the test's usual seconds on a 2-core machine, for the tests that take over ~20 s. CTest
# starts the costliest first; a fresh build folder has no timing history of its own, and without
# it the longest test (deploy.train_replay, ~4 min) would start late and end the run alone.
function(dq_add_test module unit)
  cmake_parse_arguments(T "" "TIMEOUT;COST" "LIBS;LABELS" ${ARGN})
  set(target test_${module}_${unit})
  add_executable(${target} ${CMAKE_CURRENT_SOURCE_DIR}/${unit}_test.cc)
  target_link_libraries(${target} PRIVATE dq_testing GTest::gtest_main ${T_LIBS})
  if(DQ_TEST_PCH)
    target_precompile_headers(${target} REUSE_FROM dq_testing_pch)
  endif()
  add_test(NAME ${module}.${unit} COMMAND ${target})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 300)
  endif()
  set_tests_properties(${module}.${unit} PROPERTIES TIMEOUT ${T_TIMEOUT} LABELS "${module};${T_LABELS}"
                       ENVIRONMENT "DQ_PROGRESS_INTERVAL=0;DQ_THREADS=2")
  if(T_COST)
    set_tests_properties(${module}.${unit} PROPERTIES COST ${T_COST})
  endif()
endfunction()

foreach(m core tensor autograd nn optim quant perception policy sim hw calib data_formats trainers deploy cli exports view)
  add_subdirectory(${m})
endforeach()

# scripts/table1_stats.py (Wilson, Newcombe, Fisher, Holm) against independently known values.
add_test(NAME scripts.table1_stats COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/scripts/table1_stats_test.py)
set_tests_properties(scripts.table1_stats PROPERTIES LABELS scripts TIMEOUT 120)

# scripts/function_lengths.py against C++ whose function lengths are known; then the report on
# the library and app code: it lists the longest functions and fails when one is over 150 lines
# (issue 31: none is).
add_test(NAME scripts.function_lengths COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/scripts/function_lengths_test.py)
set_tests_properties(scripts.function_lengths PROPERTIES LABELS scripts TIMEOUT 60)
add_test(NAME structure.function_lengths COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/function_lengths.py --limit 150 --top 15 --fail)
set_tests_properties(structure.function_lengths PROPERTIES LABELS structure TIMEOUT 60)
add_subdirectory(fuzz)
