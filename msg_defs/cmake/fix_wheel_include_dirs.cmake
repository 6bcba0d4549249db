# Rewrite include directories of imported targets that point into the manylinux build machine's
# /opt/python/... tree (the ros-jazzy-* PyPI wheels export those) to this build's Python and NumPy
# include directories. Deferred to the end of configure, when every imported target exists.
# Where no target names /opt/python (apt-installed ROS 2), this does nothing.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)

function(tmd_fix_wheel_include_dirs)
  get_property(_targets DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR} PROPERTY IMPORTED_TARGETS)
  foreach(_t IN LISTS _targets)
    get_target_property(_dirs ${_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_new "")
    set(_changed FALSE)
    foreach(_d IN LISTS _dirs)
      if(_d MATCHES "^/opt/python/.*numpy")
        list(APPEND _new ${Python3_NumPy_INCLUDE_DIRS})
        set(_changed TRUE)
      elseif(_d MATCHES "^/opt/python/")
        list(APPEND _new ${Python3_INCLUDE_DIRS})
        set(_changed TRUE)
      else()
        list(APPEND _new ${_d})
      endif()
    endforeach()
    if(_changed)
      list(REMOVE_DUPLICATES _new)
      set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_new}")
    endif()
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR} CALL tmd_fix_wheel_include_dirs)
