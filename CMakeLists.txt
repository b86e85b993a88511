cmake_minimum_required(VERSION 3.15)
project(omnimpc LANGUAGES C)

# The C99 core (solver, controller step, link framing) is a project of its
# own so firmware can use it without Python; here it is linked into the
# CPython extension omnimpc._core.
add_subdirectory(core)

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
Python_add_library(_core MODULE WITH_SOABI src/omnimpc/_core.c)
# numpy's C API (headers only, imported target: system includes): the step reads a
# float64 array's data directly instead of through a buffer export
target_link_libraries(_core PRIVATE omnimpc_core Python::NumPy)
# The binding is held to the core's warnings (core/CMakeLists.txt) as errors,
# and C99 like the core; it needs no exception, not even the core's
# -Wno-sign-conversion.  (CPython's headers come in through the imported
# Python::Module target, i.e. as system headers; they also pass these flags
# as plain -I includes with CPython 3.11.)
set_target_properties(_core PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(_core PRIVATE -Wall -Wextra -Werror -pedantic -Wshadow -Wconversion)
endif()
install(TARGETS _core DESTINATION omnimpc)

# Robot-link framing and signing (core/src/link.c, sha256.c) for Python: a
# plain shared library with the core's warnings as errors, loaded by cffi in
# ABI mode with the declarations of its installed headers
# (src/omnimpc/link/_ffi.py says why).
get_directory_property(OMNIMPC_WARNINGS DIRECTORY core DEFINITION OMNIMPC_WARNINGS)
add_library(omnimpc_link SHARED core/src/link.c core/src/sha256.c)
target_include_directories(omnimpc_link PRIVATE core/include)
target_compile_options(omnimpc_link PRIVATE ${OMNIMPC_WARNINGS})
set_target_properties(omnimpc_link PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON
                      C_EXTENSIONS OFF PREFIX "lib" SUFFIX ".so")
if(OMNIMPC_LIBM)
  target_link_libraries(omnimpc_link PRIVATE ${OMNIMPC_LIBM})
endif()
install(TARGETS omnimpc_link LIBRARY DESTINATION omnimpc RUNTIME DESTINATION omnimpc)
install(FILES core/include/omnimpc/link.h core/include/omnimpc/sha256.h
        DESTINATION omnimpc/_cdef)

# The fast closed loop (sim/: guidance, MPC through omc_step, the C plant of
# firmware/sim, metrics) as a shared library for batches from Python
# (omnimpc.fastloop, through ctypes).  -ffp-contract=off: no fused
# multiply-adds, so its arithmetic is CPython's (the loop agrees with
# omnimpc.loop to rounding).
add_library(omnimpc_sim SHARED sim/src/loop.c firmware/sim/omc_plant.c)
target_include_directories(omnimpc_sim PRIVATE sim/include firmware/sim)
target_link_libraries(omnimpc_sim PRIVATE omnimpc_core)
set_target_properties(omnimpc_sim PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON
                      C_EXTENSIONS OFF PREFIX "lib" OUTPUT_NAME omnimpc_sim)
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(omnimpc_sim PRIVATE -O3 -ffp-contract=off -Wall -Wextra -Werror
                         -pedantic -Wshadow -Wconversion -Wno-sign-conversion)
endif()
install(TARGETS omnimpc_sim LIBRARY DESTINATION omnimpc)

# The core's sources beside the extension: `omnimpc export` copies them into
# the files it writes (src/omnimpc/export.py; an editable install reads core/).
install(FILES core/include/omnimpc/boxqp.h core/include/omnimpc/mpc.h
        DESTINATION omnimpc/csrc/include/omnimpc)
install(FILES core/src/boxqp.c core/src/mpc.c DESTINATION omnimpc/csrc/src)
