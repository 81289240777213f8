# `import fpc`: the pybind11 extension fpc._fpc and the pure-Python package around it, assembled
# in build/python/fpc (PYTHONPATH=build/python) for Debian's python (FPC_PYTHON), or, under pip
# install . (SKBUILD), for the python running pip. No libtorch: the embedded models come through
# libfpc_learn.so, as in the CLI.
if(NOT SKBUILD)
  set(Python_EXECUTABLE ${FPC_PYTHON})
endif()
find_package(Python 3 REQUIRED COMPONENTS Interpreter Development.Module)
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG REQUIRED)
pybind11_add_module(fpc_python MODULE fpc_module.cc rlds_module.cc)
target_link_libraries(fpc_python PRIVATE fpc_runtime fpc_policy)
target_compile_definitions(fpc_python PRIVATE FPC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
set(FPC_PYTHON_DIR ${PROJECT_BINARY_DIR}/python/fpc)
set_target_properties(fpc_python PROPERTIES OUTPUT_NAME _fpc LIBRARY_OUTPUT_DIRECTORY ${FPC_PYTHON_DIR})
add_dependencies(fpc_python fpc_learn_module)
# python/fpc and its subpackages (fpc/libero/), file by file; CONFIGURE_DEPENDS: a new file is copied at the next
# build. Python's own caches (__pycache__, left by running the sources in place) are not copied.
file(GLOB_RECURSE FPC_PY_SOURCES LIST_DIRECTORIES false CONFIGURE_DEPENDS RELATIVE ${PROJECT_SOURCE_DIR}/python/fpc
     ${PROJECT_SOURCE_DIR}/python/fpc/*)
foreach(f ${FPC_PY_SOURCES})
  if(NOT f MATCHES "(^|/)__pycache__/")
    configure_file(${PROJECT_SOURCE_DIR}/python/fpc/${f} ${FPC_PYTHON_DIR}/${f} COPYONLY)
  endif()
endforeach()
# cmake --install build [--prefix /usr/local]: the package, with the shared objects it loads
# (found through $ORIGIN) and the shipped models, into Debian python's site directory for that
# prefix. pip install . (SKBUILD): the same package at the wheel's root, with the CLI in fpc/bin
# (the `fpc` command is fpc._cli, which runs it; it finds its modules and models in fpc/).
if(SKBUILD)
  set(FPC_PY_SITE ".")
else()
  set(FPC_PY_SITE "lib/python${Python_VERSION_MAJOR}.${Python_VERSION_MINOR}/dist-packages" CACHE STRING
      "where cmake --install puts the fpc package, relative to the prefix")
endif()
set(FPC_PY_TARGETS fpc_python fpc_data_proto fpc_learn_module fpc_hdf5 fpc_video)
if(FPC_HAVE_DUCKDB)
  list(APPEND FPC_PY_TARGETS fpc_lerobot)
  install(FILES ${PROJECT_BINARY_DIR}/libduckdb.so DESTINATION ${FPC_PY_SITE}/fpc)
endif()
set_target_properties(${FPC_PY_TARGETS} PROPERTIES INSTALL_RPATH "$ORIGIN")
install(TARGETS ${FPC_PY_TARGETS} LIBRARY DESTINATION ${FPC_PY_SITE}/fpc)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/python/fpc/ DESTINATION ${FPC_PY_SITE}/fpc PATTERN "__pycache__" EXCLUDE)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/models/policy ${PROJECT_SOURCE_DIR}/models/supervisor
                  ${PROJECT_SOURCE_DIR}/models/libero DESTINATION ${FPC_PY_SITE}/fpc/models)
if(SKBUILD)
  set_target_properties(fpc PROPERTIES INSTALL_RPATH "$ORIGIN/..")
  install(TARGETS fpc RUNTIME DESTINATION ${FPC_PY_SITE}/fpc/bin)
endif()
