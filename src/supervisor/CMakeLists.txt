add_library(fpc_supervisor language.cc answer_render.cc answer_parse.cc prompt.cc correction.cc)
target_link_libraries(fpc_supervisor PUBLIC fpc_core)
