cmake_minimum_required(VERSION 3.15)
project(omnimpc_core LANGUAGES C)

option(OMNIMPC_BUILD_TESTS "Build the C unit tests" ON)
option(OMNIMPC_BUILD_BENCH "Build the C benchmark program omnimpc_bench" ON)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  set(OMNIMPC_WARNINGS -Wall -Wextra -Werror -pedantic -Wshadow -Wconversion -Wno-sign-conversion)
endif()

file(GLOB OMNIMPC_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.c)
add_library(omnimpc_core STATIC ${OMNIMPC_CORE_SOURCES})
target_include_directories(omnimpc_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_options(omnimpc_core PRIVATE ${OMNIMPC_WARNINGS})
find_library(OMNIMPC_LIBM m)
if(OMNIMPC_LIBM)
  target_link_libraries(omnimpc_core PUBLIC ${OMNIMPC_LIBM})
endif()

if(OMNIMPC_BUILD_TESTS)
  enable_testing()
  file(GLOB OMNIMPC_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/test_*.c)
  foreach(src ${OMNIMPC_TEST_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE omnimpc_core)
    target_compile_options(${name} PRIVATE ${OMNIMPC_WARNINGS})
    add_test(NAME ${name} COMMAND ${name})
  endforeach()
  # the fast closed loop (../sim, with the C plant of ../firmware/sim) on its own
  set(OMNIMPC_SIM_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../sim)
  if(EXISTS ${OMNIMPC_SIM_DIR}/tests/test_loop.c)
    add_executable(test_sim_loop ${OMNIMPC_SIM_DIR}/tests/test_loop.c
                   ${OMNIMPC_SIM_DIR}/src/loop.c
                   ${CMAKE_CURRENT_SOURCE_DIR}/../firmware/sim/omc_plant.c)
    target_include_directories(test_sim_loop PRIVATE ${OMNIMPC_SIM_DIR}/include
                               ${CMAKE_CURRENT_SOURCE_DIR}/../firmware/sim
                               ${CMAKE_CURRENT_SOURCE_DIR}/tests)
    target_link_libraries(test_sim_loop PRIVATE omnimpc_core)
    target_compile_options(test_sim_loop PRIVATE ${OMNIMPC_WARNINGS} -ffp-contract=off)
    add_test(NAME test_sim_loop COMMAND test_sim_loop)
  endif()
endif()

if(OMNIMPC_BUILD_BENCH)
  add_executable(omnimpc_bench ${CMAKE_CURRENT_SOURCE_DIR}/bench/bench_step.c)
  target_link_libraries(omnimpc_bench PRIVATE omnimpc_core)
  target_compile_options(omnimpc_bench PRIVATE ${OMNIMPC_WARNINGS})
endif()
