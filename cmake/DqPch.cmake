# One precompiled header (cmake/dq_pch.h) for the libraries whose files share the same compile
# definitions and -fPIC: they reuse the PCH that dq_pch builds. About 4 s of header parsing saved
# per file on the 2-core machine (the build is mostly template-heavy headers: Eigen, nlohmann/json,
# OpenCV, fmt). Targets with definitions of their own (PCL's, NLopt's, glog's) would make GCC
# refuse the shared header, so they are left out. DQ_PCH=OFF builds without it.
option(DQ_PCH "Precompile the libraries' common headers once (cmake/dq_pch.h)" ON)
if(DQ_PCH)
  add_library(dq_pch STATIC ${PROJECT_SOURCE_DIR}/cmake/dq_pch.cc)
  target_link_libraries(dq_pch PRIVATE Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt)
  target_include_directories(dq_pch PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_precompile_headers(dq_pch PRIVATE ${PROJECT_SOURCE_DIR}/cmake/dq_pch.h)
  target_compile_options(dq_pch PRIVATE -Winvalid-pch)
endif()

# dq_use_pch(<targets...>): the targets compile with dq_pch's header.
function(dq_use_pch)
  if(NOT DQ_PCH)
    return()
  endif()
  foreach(t ${ARGN})
    target_precompile_headers(${t} REUSE_FROM dq_pch)
    target_compile_options(${t} PRIVATE -Winvalid-pch)
  endforeach()
endfunction()
