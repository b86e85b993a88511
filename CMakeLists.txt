cmake_minimum_required(VERSION 3.15)
project(omnimpc LANGUAGES C)

# The C99 core (solver, controller step, link framing) is a project of its
# own so firmware can use it without Python; here it is linked into the
# CPython extension omnimpc._core.
add_subdirectory(core)

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
Python_add_library(_core MODULE WITH_SOABI src/omnimpc/_core.c)
target_link_libraries(_core PRIVATE omnimpc_core)
install(TARGETS _core DESTINATION omnimpc)

# Robot-link framing (core/src/link.c) for Python.
Python_add_library(_link MODULE WITH_SOABI src/omnimpc/_link.c)
target_link_libraries(_link PRIVATE omnimpc_core)
install(TARGETS _link DESTINATION omnimpc)
