# libdq: one folder per module. Each module's public headers sit at the top of its
# folder (included as "module/header.h"), private code in module/internal/.
# A module folder's CMakeLists.txt defines the target dq_<module>.
set(DQ_MODULES core tensor autograd nn optim quant perception policy sim hw)
set(DQ_SKIP_MODULES "" CACHE STRING "Modules to leave out of this build (development aid), e.g. \"sim;policy\"")
foreach(m ${DQ_MODULES})
  if(m IN_LIST DQ_SKIP_MODULES)
    continue()
  endif()
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${m}/CMakeLists.txt)
    add_subdirectory(${m})
  endif()
endforeach()
