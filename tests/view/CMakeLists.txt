# dq view's server rules and content over HTTP (sample_data, the shipped policy, small folders).
dq_add_test(view server LIBS dq_view)
target_link_libraries(test_view_server PRIVATE Boost::headers)
# The page in headless Chromium: the three views (sample_data, folders laid out as dq eval and
# dq train write them, the shipped policy); view_browser.h holds the shared checks.
dq_add_test(view page LIBS dq_view)
target_link_libraries(test_view_page PRIVATE Boost::headers)
# `dq view` itself, and the views of what a tiny trained run and dq eval --video of it wrote.
dq_add_test(view command LIBS dq_cli dq_view TIMEOUT 900)
target_link_libraries(test_view_command PRIVATE Boost::headers)
target_sources(test_view_command PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc
               ${PROJECT_SOURCE_DIR}/tests/deploy/tiny_run.cc)
