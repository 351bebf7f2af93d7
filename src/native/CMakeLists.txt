# The compiled sample period of armtrack's sampled loop (module _armtrack_native).
#
# Built by scikit-build-core during `pip install`, against the Pinocchio C++ library and headers
# that the `pin` wheel ships (its cmeel prefix) and Eigen from `cmeel-eigen`. Where no C++
# compiler or no Pinocchio is found, nothing is built and armtrack runs its Python path.
cmake_minimum_required(VERSION 3.18)
project(armtrack_native LANGUAGES NONE)

# The robot descriptions ship inside the package whatever happens below.
install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/../../urdf/ DESTINATION armtrack/_urdf)

# What this build did, installed next to the extension as the module _armtrack_build
# (armtrack --version and summary.json read it): whether the compiled sample period was
# built and, when it was not, why. A skipped build also prints one line at configure time.
function(armtrack_build_note built reason)
  if(built)
    set(_text "COMPILED = True\nREASON = \"\"\n")
  else()
    message(NOTICE "armtrack: the compiled sample period is not built (${reason}); armtrack will run its Python path")
    string(REPLACE "\"" "'" _reason "${reason}")
    set(_text "COMPILED = False\nREASON = \"${_reason}\"\n")
  endif()
  file(WRITE "${CMAKE_CURRENT_BINARY_DIR}/_armtrack_build.py"
       "\"\"\"Written by armtrack's build (src/native/CMakeLists.txt): was the compiled sample period built?\"\"\"\n\n${_text}")
  install(FILES "${CMAKE_CURRENT_BINARY_DIR}/_armtrack_build.py" DESTINATION .)
endfunction()

if(DEFINED ENV{ARMTRACK_NO_NATIVE} AND NOT "$ENV{ARMTRACK_NO_NATIVE}" STREQUAL "" AND NOT "$ENV{ARMTRACK_NO_NATIVE}" STREQUAL "0")
  armtrack_build_note(FALSE "ARMTRACK_NO_NATIVE=$ENV{ARMTRACK_NO_NATIVE} was set at install")
  return()
endif()

include(CheckLanguage)
check_language(CXX)
if(NOT CMAKE_CXX_COMPILER)
  armtrack_build_note(FALSE "no C++ compiler was found at install")
  return()
endif()
enable_language(CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)
# The cmeel prefixes of the build environment: that of the `pin` wheel (the Python package
# `pinocchio` lives in <prefix>/lib/pythonX.Y/site-packages/pinocchio) and every
# <site-packages>/cmeel.prefix on sys.path (pip's isolated build environment installs
# cmeel-eigen into an overlay of its own, whose .pth files are not processed).
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c "
import importlib.util, pathlib, sys
found = []
spec = importlib.util.find_spec('pinocchio')
if spec is not None and spec.origin:
    found.append(pathlib.Path(spec.origin).resolve().parents[4])
found += [pathlib.Path(p, 'cmeel.prefix') for p in sys.path if p and pathlib.Path(p, 'cmeel.prefix').is_dir()]
print(';'.join(dict.fromkeys(str(p) for p in found)), end='')"
  OUTPUT_VARIABLE CMEEL_PREFIXES RESULT_VARIABLE _pin_rc ERROR_QUIET)
message(STATUS "armtrack: cmeel prefixes: ${CMEEL_PREFIXES}")
set(_inc "")
set(_eigen "")
set(_lib "")
foreach(_p IN LISTS CMEEL_PREFIXES)
  list(APPEND _inc "${_p}/include")
  list(APPEND _eigen "${_p}/include/eigen3")
  list(APPEND _lib "${_p}/lib")
endforeach()
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG QUIET)
# Pinocchio's headers and its explicitly instantiated library, as the pin wheel lays them out
# (its CMake package would also ask for urdfdom and coal, which this module does not use).
find_path(PINOCCHIO_INCLUDE_DIR pinocchio/multibody.hpp HINTS ${_inc} NO_DEFAULT_PATH)
find_path(EIGEN_INCLUDE_DIR Eigen/Dense HINTS ${_eigen} NO_DEFAULT_PATH)
find_library(PINOCCHIO_LIBRARY pinocchio_default HINTS ${_lib} NO_DEFAULT_PATH)
find_library(BOOST_SERIALIZATION_LIBRARY boost_serialization HINTS ${_lib} NO_DEFAULT_PATH)
if(NOT nanobind_FOUND OR NOT PINOCCHIO_INCLUDE_DIR OR NOT EIGEN_INCLUDE_DIR OR NOT PINOCCHIO_LIBRARY
   OR NOT BOOST_SERIALIZATION_LIBRARY)
  armtrack_build_note(FALSE "Pinocchio's C++ library (pin wheel), Eigen (cmeel-eigen) or nanobind was not found in the build environment")
  return()
endif()
armtrack_build_note(TRUE "")

nanobind_add_module(_armtrack_native NB_STATIC src/period.cpp src/compensation.cpp src/run.cpp src/loop.cpp src/serialize.cpp src/module.cpp)
target_include_directories(_armtrack_native SYSTEM PRIVATE "${PINOCCHIO_INCLUDE_DIR}" "${EIGEN_INCLUDE_DIR}")
target_link_libraries(_armtrack_native PRIVATE "${PINOCCHIO_LIBRARY}" "${BOOST_SERIALIZATION_LIBRARY}")
# The definitions Pinocchio's own CMake package gives its users.
target_compile_definitions(_armtrack_native PRIVATE PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION
  BOOST_MPL_LIMIT_LIST_SIZE=30 BOOST_MPL_LIMIT_VECTOR_SIZE=30 BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS
  BOOST_FUSION_INVOKE_MAX_ARITY=12)
# the period's files call Pinocchio's algorithms with the argument types the library instantiates, so they
# compile in seconds; -O3 for their own arithmetic. No -march=native: Eigen's alignment would then
# differ from the library's (a crash, not a speed-up).
target_compile_options(_armtrack_native PRIVATE -O2)
set_source_files_properties(src/period.cpp src/compensation.cpp src/run.cpp PROPERTIES COMPILE_OPTIONS "-O3")
# At run time the libraries are those of the installed `pin` wheel, next to this module in
# site-packages.
set_target_properties(_armtrack_native PROPERTIES INSTALL_RPATH "$ORIGIN/cmeel.prefix/lib" BUILD_WITH_INSTALL_RPATH OFF)
# PINOCCHIO_VERSION (pinocchio/config.hpp) records the headers built against.
install(TARGETS _armtrack_native LIBRARY DESTINATION .)
