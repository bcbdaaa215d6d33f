# dq_view: the local results viewer behind `dq view` (view.h): a GET-only server on 127.0.0.1 with
# the teleop server's Host/Origin rules, and the content of a dataset, an evaluation or a run
# folder. The page (page/*.html, *.js, *.css) is compiled in by page/embed.cmake. Not on dq_hw
# (which brings the drivers): the server is its own, small.
set(DQ_VIEW_PAGE ${CMAKE_CURRENT_SOURCE_DIR}/page/index.html ${CMAKE_CURRENT_SOURCE_DIR}/page/app.js
    ${CMAKE_CURRENT_SOURCE_DIR}/page/style.css)
set(DQ_VIEW_PAGE_CC ${CMAKE_BINARY_DIR}/generated/view_page.cc)
add_custom_command(OUTPUT ${DQ_VIEW_PAGE_CC}
                   COMMAND ${CMAKE_COMMAND} -DOUT=${DQ_VIEW_PAGE_CC} "-DFILES=${DQ_VIEW_PAGE}"
                           -P ${CMAKE_CURRENT_SOURCE_DIR}/page/embed.cmake
                   DEPENDS ${DQ_VIEW_PAGE} ${CMAKE_CURRENT_SOURCE_DIR}/page/embed.cmake
                   COMMENT "Embedding lib/view/page" VERBATIM)
add_library(dq_view site.cc server.cc internal/dataset.cc internal/results.cc ${DQ_VIEW_PAGE_CC})
target_include_directories(dq_view PUBLIC ${PROJECT_SOURCE_DIR}/lib ${PROJECT_SOURCE_DIR})
target_link_libraries(dq_view PUBLIC dq_core dq_episode PRIVATE dq_perception Threads::Threads Boost::headers
                      ${OpenCV_LIBS})
