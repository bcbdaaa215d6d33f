dq_add_test(data_formats episode LIBS dq_episode)
dq_add_test(data_formats npy LIBS dq_episode)
# The restricted unpickler against hostile pickles (lengths, memo cycles, nesting, expansion).
dq_add_test(data_formats pickle LIBS dq_episode)
dq_add_test(data_formats corpus LIBS dq_episode)

# The SIGKILL test runs a separate writer process and kills it at random points.
add_executable(episode_writer_child ${CMAKE_CURRENT_SOURCE_DIR}/episode_writer_child.cc)
target_link_libraries(episode_writer_child PRIVATE dq_testing)
dq_add_test(data_formats crash LIBS dq_episode)
target_compile_definitions(test_data_formats_crash PRIVATE
  DQ_WRITER_CHILD="$<TARGET_FILE:episode_writer_child>")
add_dependencies(test_data_formats_crash episode_writer_child)

# The Python reader in EPISODE.md, run with numpy + PIL only on an episode the C++ writer wrote.
add_executable(episode_fixture ${CMAKE_CURRENT_SOURCE_DIR}/episode_fixture.cc)
target_link_libraries(episode_fixture PRIVATE dq_testing)
add_test(NAME data_formats.python_reader
  COMMAND sh -c "rm -rf \"$0\" && \"$1\" \"$0\" && ${Python3_EXECUTABLE} \"$2\" \"$3\" \"$0\""
          ${CMAKE_CURRENT_BINARY_DIR}/python_fixture $<TARGET_FILE:episode_fixture>
          ${CMAKE_CURRENT_SOURCE_DIR}/python_reader_test.py ${PROJECT_SOURCE_DIR}/lib/data_formats/EPISODE.md)
set_tests_properties(data_formats.python_reader PROPERTIES LABELS "data_formats;python" TIMEOUT 120)

dq_add_test(data_formats import_rise LIBS dq_episode dq_calib LABELS python)
target_compile_definitions(test_data_formats_import_rise PRIVATE DQ_PYTHON="${Python3_EXECUTABLE}")
