find_package(GTest REQUIRED)
include(GoogleTest)
file(GLOB SURFALIGN_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_executable(surfalign_tests ${SURFALIGN_TEST_SOURCES})
target_link_libraries(surfalign_tests PRIVATE surfalign_engine GTest::gtest_main)
target_include_directories(surfalign_tests PRIVATE ${PROJECT_SOURCE_DIR}/engine/src)
# Tests that read ../shared/data skip themselves when it is absent.
target_compile_definitions(surfalign_tests PRIVATE
  SURFALIGN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(surfalign_tests DISCOVERY_TIMEOUT 60)
