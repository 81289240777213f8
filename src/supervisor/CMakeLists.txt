add_library(fpc_supervisor language.cc answer_render.cc answer_parse.cc prompt.cc correction.cc language_json.cc
                           trigger.cc)
target_link_libraries(fpc_supervisor PUBLIC fpc_core nlohmann_json::nlohmann_json)
