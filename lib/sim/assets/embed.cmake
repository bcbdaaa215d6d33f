# Writes a C++ source holding each mesh and task file of lib/sim/assets as a string (the built-in tasks'
# objects ship inside the program; they are still read through assimp like any mesh file).
# -DOUT=<file.cc> -DFILES=<a;b;...>
set(body "// Generated from lib/sim/assets by embed.cmake: do not edit.\n#include \"sim/internal/assets.h\"\n\nnamespace dq::sim::internal {\n")
foreach(f ${FILES})
  file(READ ${f} text)
  get_filename_component(name ${f} NAME)
  string(MAKE_C_IDENTIFIER ${name} id)
  string(APPEND body "const std::string& asset_${id}() {\n  static const std::string s = R\"dqasset(${text})dqasset\";\n  return s;\n}\n")
endforeach()
string(APPEND body "}  // namespace dq::sim::internal\n")
file(WRITE ${OUT}.tmp "${body}")
execute_process(COMMAND ${CMAKE_COMMAND} -E copy_if_different ${OUT}.tmp ${OUT})
