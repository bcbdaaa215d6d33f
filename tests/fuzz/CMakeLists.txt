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
# The glove, XR and Modbus parsers are compiled into their harness from their own sources rather
# than linked from dq_hw, which would bring all of dq_sim and MuJoCo into the sanitizer build.
set(DQ_FUZZ_LIBS_xr dq_episode NLopt::nlopt)
set(DQ_FUZZ_SRCS_xr lib/hw/xr_teleop.cc lib/hw/hand_retarget.cc lib/sim/robot.cc)
set(DQ_FUZZ_LIBS_glove dq_episode)
set(DQ_FUZZ_SRCS_glove lib/hw/glove.cc)
set(DQ_FUZZ_LIBS_modbus)
set(DQ_FUZZ_SRCS_modbus lib/hw/modbus_rtu.cc)

if(NOT DQ_FUZZ)
  add_library(dq_fuzz_replay STATIC replay_main.cc)
endif()
foreach(name ${DQ_FUZZ_NAMES})
  if(DQ_FUZZ)
    set(target fuzz_${name})
    add_executable(${target} ${name}_fuzz.cc)
    target_compile_options(${target} PRIVATE -fsanitize=fuzzer)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
  else()
    set(target test_fuzz_${name})
    add_executable(${target} ${name}_fuzz.cc)
    target_link_libraries(${target} PRIVATE dq_fuzz_replay)
    add_test(NAME fuzz.${name} COMMAND ${target} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
    set_tests_properties(fuzz.${name} PROPERTIES LABELS fuzz TIMEOUT 120)
  endif()
  # In the normal build dq_hw is built anyway: link it rather than compile its sources again.
  if(DQ_FUZZ)
    foreach(src ${DQ_FUZZ_SRCS_${name}})
      target_sources(${target} PRIVATE ${PROJECT_SOURCE_DIR}/${src})
    endforeach()
  elseif(DQ_FUZZ_SRCS_${name})
    target_link_libraries(${target} PRIVATE dq_hw)
  endif()
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/lib)
  target_link_libraries(${target} PRIVATE ${DQ_FUZZ_LIBS_${name}})
endforeach()
