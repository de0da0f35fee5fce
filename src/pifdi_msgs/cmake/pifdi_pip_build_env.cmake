# Build support for installing pifdi_msgs with pip against the ROS 2 wheels
# from PyPI (scikit-build-core backend, see pyproject.toml).
#
# Both functions are harmless on a normal ROS 2 install built with colcon:
#  * pifdi_msgs_setup_ament_prefix_path() only acts when scikit-build-core
#    drives the build (SKBUILD is defined);
#  * pifdi_msgs_fix_generator_py_includes() only rewrites include directories
#    that do not exist on this machine, which never happens with the
#    distribution's packages.

# Pitfall: with the wheels, nothing sources a setup script, so AMENT_PREFIX_PATH
# is unset (or names another prefix) at configure time and rosidl fails with
# "No 'rosidl_typesupport_c' found". Point it (and CMAKE_PREFIX_PATH) at the
# prefix(es) of the Python environment doing the build: pip's isolated build
# env (overlay/), or the venv itself with --no-build-isolation. The prefixes
# are derived from the site-packages directories on the interpreter's sys.path
# (<prefix>/lib/pythonX.Y/site-packages) and kept only if they hold an ament
# resource index. In an isolated build the target venv is not on sys.path, so
# its ament packages (e.g. an older pifdi_msgs) stay invisible to the build.
function(pifdi_msgs_setup_ament_prefix_path)
  if(NOT DEFINED SKBUILD)
    return()
  endif()
  if(DEFINED Python3_EXECUTABLE)
    set(_py "${Python3_EXECUTABLE}")
  elseif(DEFINED Python_EXECUTABLE)
    set(_py "${Python_EXECUTABLE}")
  else()
    find_package(Python3 REQUIRED COMPONENTS Interpreter)
    set(_py "${Python3_EXECUTABLE}")
  endif()
  set(_script [=[
import os, sys
cands = [p for p in sys.path if os.path.basename(p.rstrip(os.sep)) == 'site-packages']
out = []
for sp in cands:
    prefix = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(sp))))
    index = os.path.join(prefix, 'share', 'ament_index', 'resource_index', 'packages')
    if os.path.isdir(index) and prefix not in out:
        out.append(prefix)
sys.stdout.write(';'.join(out))
]=])
  execute_process(
    COMMAND "${_py}" -c "${_script}"
    OUTPUT_VARIABLE _prefixes
    RESULT_VARIABLE _rc
    OUTPUT_STRIP_TRAILING_WHITESPACE)
  if(NOT _rc EQUAL 0 OR _prefixes STREQUAL "")
    message(FATAL_ERROR
      "pifdi_msgs: no ament prefix found in the Python build environment "
      "(${_py}); are the ROS 2 build requirements installed?")
  endif()
  string(REPLACE ";" ":" _colon "${_prefixes}")
  if(DEFINED ENV{AMENT_PREFIX_PATH} AND NOT "$ENV{AMENT_PREFIX_PATH}" STREQUAL "")
    set(ENV{AMENT_PREFIX_PATH} "${_colon}:$ENV{AMENT_PREFIX_PATH}")
  else()
    set(ENV{AMENT_PREFIX_PATH} "${_colon}")
  endif()
  set(CMAKE_PREFIX_PATH ${_prefixes} ${CMAKE_PREFIX_PATH} PARENT_SCOPE)
  message(STATUS "pifdi_msgs: AMENT_PREFIX_PATH=$ENV{AMENT_PREFIX_PATH}")
endfunction()

# Pitfall: the wheels export <pkg>::<pkg>__rosidl_generator_py targets whose
# INTERFACE_INCLUDE_DIRECTORIES name the Python and numpy include dirs of the
# machine that built the wheels (/opt/python/...). CMake refuses to generate
# ("includes non-existent path"). Replace every non-existent absolute entry of
# such imported targets by this build's Python and numpy include dirs. Must be
# called at the end of the top-level CMakeLists.txt (imported targets are
# directory scoped and are checked only at generate time).
function(pifdi_msgs_fix_generator_py_includes)
  if(CMAKE_VERSION VERSION_LESS 3.21)
    return()  # no IMPORTED_TARGETS property; nothing to do on old CMake
  endif()
  get_property(_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  set(_fixed "")
  foreach(_t IN LISTS _targets)
    if(NOT _t MATCHES "__rosidl_generator_py$")
      continue()
    endif()
    get_target_property(_incs ${_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _incs)
      continue()
    endif()
    set(_keep "")
    set(_stale FALSE)
    foreach(_d IN LISTS _incs)
      if(IS_ABSOLUTE "${_d}" AND NOT _d MATCHES "\\$<" AND NOT EXISTS "${_d}")
        set(_stale TRUE)
      else()
        list(APPEND _keep "${_d}")
      endif()
    endforeach()
    if(_stale)
      if(NOT DEFINED _py_incs)
        find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
        set(_py_incs ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
      endif()
      list(APPEND _keep ${_py_incs})
      list(REMOVE_DUPLICATES _keep)
      set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_keep}")
      list(APPEND _fixed ${_t})
    endif()
  endforeach()
  if(_fixed)
    message(STATUS "pifdi_msgs: replaced stale Python/numpy include dirs of: ${_fixed}")
  endif()
endfunction()
