# Fuzz harnesses (docs/fuzzing.md): tests/fuzz/<name>_fuzz.cc, each a libFuzzer entry point
# (LLVMFuzzerTestOneInput) on one of dq's parsers of untrusted bytes, with its seed corpus in
# corpus/<name>/ (seeds and the inputs of fixed findings).
#  - Normal build: test_fuzz_<name> = the harness + replay_main.cc, run by CTest as fuzz.<name>
#    (label fuzz) over corpus/<name>/: every committed input, on every build.
#  - DQ_FUZZ=ON (scripts/fuzz.sh, clang, ASan+UBSan): fuzz_<name>, a libFuzzer binary.
set(DQ_FUZZ_NAMES episode safetensors npy pickle yaml rig protocol task xr glove modbus)
set(DQ_FUZZ_LIBS_episode dq_episode)
set(DQ_FUZZ_LIBS_safetensors dq_episode)
set(DQ_FUZZ_LIBS_npy dq_episode)
set(DQ_FUZZ_LIBS_pickle dq_episode)
set(DQ_FUZZ_LIBS_yaml dq_core)
set(DQ_FUZZ_LIBS_rig dq_hw)
set(DQ_FUZZ_LIBS_protocol dq_core)  # the protocol's field table only: see protocol_fuzz.cc
set(DQ_FUZZ_LIBS_task dq_sim)
set(DQ_FUZZ_LIBS_xr dq_hw)
set(DQ_FUZZ_LIBS_glove dq_hw)
set(DQ_FUZZ_LIBS_modbus dq_hw)

foreach(name ${DQ_FUZZ_NAMES})
  if(DQ_FUZZ)
    set(target fuzz_${name})
    add_executable(${target} ${name}_fuzz.cc)
    target_compile_options(${target} PRIVATE -fsanitize=fuzzer)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
  else()
    set(target test_fuzz_${name})
    add_executable(${target} ${name}_fuzz.cc replay_main.cc)
    add_test(NAME fuzz.${name} COMMAND ${target} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
    set_tests_properties(fuzz.${name} PROPERTIES LABELS fuzz TIMEOUT 120)
  endif()
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/lib)
  target_link_libraries(${target} PRIVATE ${DQ_FUZZ_LIBS_${name}})
endforeach()
