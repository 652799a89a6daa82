# One test binary: the unit tests live beside the code they test.
add_executable(svodag_tests
  ${PROJECT_SOURCE_DIR}/core/morton_test.cpp
)
target_link_libraries(svodag_tests PRIVATE svodag::pipeline svodag::formats GTest::gtest_main)
include(GoogleTest)
gtest_discover_tests(svodag_tests DISCOVERY_TIMEOUT 60)
