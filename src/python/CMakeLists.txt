# `import fpc`: the pybind11 extension fpc._fpc and the pure-Python package around it, assembled
# in build/python/fpc (PYTHONPATH=build/python) for Debian's python (FPC_PYTHON). No libtorch:
# the embedded models come through libfpc_learn.so, as in the CLI.
set(Python_EXECUTABLE ${FPC_PYTHON})
find_package(Python 3 REQUIRED COMPONENTS Interpreter Development.Module)
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG REQUIRED)
pybind11_add_module(fpc_python MODULE fpc_module.cc)
target_link_libraries(fpc_python PRIVATE fpc_runtime fpc_policy)
target_compile_definitions(fpc_python PRIVATE FPC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
set(FPC_PYTHON_DIR ${PROJECT_BINARY_DIR}/python/fpc)
set_target_properties(fpc_python PROPERTIES OUTPUT_NAME _fpc LIBRARY_OUTPUT_DIRECTORY ${FPC_PYTHON_DIR})
add_dependencies(fpc_python fpc_learn_module)
file(GLOB FPC_PY_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/python/fpc/*)
foreach(f ${FPC_PY_SOURCES})
  get_filename_component(name ${f} NAME)
  configure_file(${f} ${FPC_PYTHON_DIR}/${name} COPYONLY)
endforeach()
# cmake --install build [--prefix /usr/local]: the package into Debian's python's site directory.
execute_process(COMMAND ${FPC_PYTHON} -c "import sysconfig; print(sysconfig.get_path('platlib', vars={'platbase': '.'}))"
                OUTPUT_VARIABLE FPC_PY_SITE OUTPUT_STRIP_TRAILING_WHITESPACE)
install(DIRECTORY ${FPC_PYTHON_DIR} DESTINATION ${FPC_PY_SITE})
