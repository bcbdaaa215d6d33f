# Browser-playable videos: the file's boxes, decoded frames, and playback in headless Chromium.
dq_add_test(exports video LIBS dq_exports TIMEOUT 120)
target_link_libraries(test_exports_video PRIVATE Boost::headers)

# The independent readers of the exports from the npm registry, installed once into the build
# tree (a fixture of the export test; needs the registry the first time).
set(DQ_NPM_DIR ${CMAKE_CURRENT_BINARY_DIR}/npm)
add_test(NAME exports.npm_readers
  COMMAND sh -c "test -f \"$0/node_modules/hyparquet/package.json\" && test -f \"$0/node_modules/@mcap/core/package.json\" || ${DQ_NPM} install --no-audit --no-fund --prefix \"$0\" hyparquet@1.33.0 @mcap/core@2.2.2"
          ${DQ_NPM_DIR})
set_tests_properties(exports.npm_readers PROPERTIES FIXTURES_SETUP npm_readers LABELS "exports;npm" TIMEOUT 300)

# zarr, robomimic, MCAP, LeRobot opened by python3-zarr, python3-h5py, @mcap/core, hyparquet.
dq_add_test(exports dataset_export LIBS dq_exports LABELS "python;npm" TIMEOUT 300)
target_compile_definitions(test_exports_dataset_export PRIVATE DQ_PYTHON="${Python3_EXECUTABLE}"
                           DQ_NODE_MODULES="${DQ_NPM_DIR}/node_modules")
set_tests_properties(exports.dataset_export PROPERTIES FIXTURES_REQUIRED npm_readers)

# PLY cloud dumps of dq deploy / dq train, read back by PCL's reader (its own unit, baseline ISA).
find_package(PCL 1.12 QUIET COMPONENTS common io)
dq_add_test(exports cloud_dump LIBS dq_cli TIMEOUT 600)
target_sources(test_exports_cloud_dump PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc
               ${PROJECT_SOURCE_DIR}/tests/deploy/tiny_run.cc ${CMAKE_CURRENT_SOURCE_DIR}/pcl_read.cc)
target_link_libraries(test_exports_cloud_dump PRIVATE ${PCL_IO_LIBRARIES} ${PCL_COMMON_LIBRARIES})
# As lib/perception does: target-level, so that CMake drops /usr/include (PCL lists it; as -isystem
# it breaks libstdc++'s #include_next) and the -D of PCL_DEFINITIONS.
target_include_directories(test_exports_cloud_dump SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(test_exports_cloud_dump PRIVATE ${PCL_DEFINITIONS})
set_source_files_properties(pcl_read.cc PROPERTIES COMPILE_OPTIONS "-march=x86-64;-mtune=generic")

# dq data export --format ... on the command line.
dq_add_test(exports export_cli LIBS dq_cli TIMEOUT 120)
target_sources(test_exports_export_cli PRIVATE ${PROJECT_SOURCE_DIR}/tests/testing/run_dq.cc)
