# Writes a C++ source holding each file of lib/view/page as a string, so the viewer's page ships
# inside the program (never read from the source tree at run time).
# -DOUT=<file.cc> -DFILES=<a;b;...>
set(body "// Generated from lib/view/page by embed.cmake: do not edit.\n#include \"view/internal/content.h\"\n\nnamespace dq::view::internal {\n")
foreach(f ${FILES})
  file(READ ${f} text)
  get_filename_component(name ${f} NAME)
  string(MAKE_C_IDENTIFIER ${name} id)
  string(FIND "${text}" ")dqpage\"" bad)
  if(NOT bad EQUAL -1)
    message(FATAL_ERROR "${f} contains the raw-string delimiter )dqpage\"")
  endif()
  string(APPEND body "const std::string& asset_${id}() {\n  static const std::string s = R\"dqpage(${text})dqpage\";\n  return s;\n}\n")
endforeach()
string(APPEND body "}  // namespace dq::view::internal\n")
file(WRITE ${OUT}.tmp "${body}")
execute_process(COMMAND ${CMAKE_COMMAND} -E copy_if_different ${OUT}.tmp ${OUT})
