# libdq: one folder per module. Each module's public headers sit at the top of its
# folder (included as "module/header.h"), private code in module/internal/.
# A module folder's CMakeLists.txt defines the target dq_<module>.
set(DQ_MODULES core data_formats tensor autograd nn optim quant perception policy sim hw calib exports view)
foreach(m ${DQ_MODULES})
  add_subdirectory(${m})
endforeach()
