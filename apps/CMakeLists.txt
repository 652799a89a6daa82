add_executable(svodag svodag.cpp)
target_link_libraries(svodag PRIVATE svodag::pipeline svodag::render svodag::formats CLI11::CLI11 nlohmann_json::nlohmann_json)

add_executable(svodag-serve svodag_serve.cpp)
target_link_libraries(svodag-serve PRIVATE svodag::service svodag::pipeline CLI11::CLI11)
