include(GoogleTest)

function(fpc_test name)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ${ARGN} GTest::gtest GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

fpc_test(chunk_history_test fpc_core)
fpc_test(fusion_test fpc_fusion)
fpc_test(answer_test fpc_supervisor)
fpc_test(prompt_test fpc_supervisor)
fpc_test(correction_test fpc_supervisor)

# Cross-checks against independent Python/numpy implementations, and the CLI as a user runs it.
add_test(NAME fusion_numpy_crosscheck
         COMMAND ${FPC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/fusion_crosscheck.py $<TARGET_FILE:fpc>)
add_test(NAME cli_test COMMAND ${FPC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.py $<TARGET_FILE:fpc>)

fpc_test(data_test fpc_data)
if(TARGET fpc_lerobot)
  add_dependencies(data_test fpc_lerobot)  # the LeRobot writer's tests load it
endif()
target_include_directories(data_test PRIVATE ${HDF5_INCLUDE_DIRS})
target_link_libraries(data_test PRIVATE ${HDF5_CXX_LIBRARIES} ${HDF5_C_LIBRARIES})
target_compile_definitions(data_test PRIVATE FPC_BRIDGE_DIR="${PROJECT_SOURCE_DIR}/data/rlds/bridge_dataset/1.0.0"
                                             FPC_PYTHON="${FPC_PYTHON}" FPC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_test(NAME gen_data_cli_test
         COMMAND ${FPC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/gen_data_cli_test.py $<TARGET_FILE:fpc> ${PROJECT_SOURCE_DIR})

fpc_test(sim_test fpc_sim)
target_compile_definitions(sim_test PRIVATE FPC_PYTHON="${FPC_PYTHON}" FPC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_test(NAME sim_cli_test COMMAND ${FPC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/sim_cli_test.py $<TARGET_FILE:fpc>)

fpc_test(learn_test fpc_learn fpc_sim)
target_compile_definitions(learn_test PRIVATE FPC_PYTHON="${FPC_PYTHON}" FPC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

fpc_test(policy_test fpc_policy)
fpc_test(runtime_test fpc_runtime)
target_compile_definitions(runtime_test PRIVATE FPC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(runtime_test fpc_learn_module)
add_test(NAME eval_cli_test
         COMMAND ${FPC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/eval_cli_test.py $<TARGET_FILE:fpc> ${PROJECT_SOURCE_DIR})

# fpc eval --shard I/N and fpc eval merge against one process on the same grid.
add_test(NAME eval_shard_test COMMAND ${FPC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/eval_shard_test.py $<TARGET_FILE:fpc>)

# scripts/slurm on a one-node Slurm cluster the test starts (munge, slurmctld, slurmd; root only).
add_test(NAME slurm_test COMMAND ${FPC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/slurm_test.py $<TARGET_FILE:fpc>
                                 ${PROJECT_SOURCE_DIR})
set_tests_properties(slurm_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)

# The libFuzzer targets (fuzz/), 10 s each, when clang is there (scripts/setup.sh installs it).
find_program(FPC_CLANGXX clang++)
if(FPC_CLANGXX)
  add_test(NAME fuzz_smoke COMMAND ${PROJECT_SOURCE_DIR}/scripts/fuzz.sh 10 ${PROJECT_BINARY_DIR})
  set_tests_properties(fuzz_smoke PROPERTIES TIMEOUT 900 RUN_SERIAL TRUE)
endif()

# The tests against the real peer code run on the published peers' python: .venv, which
# scripts/setup.sh makes from requirements.txt (tests/peer_python.sh skips them without it, and fails
# them under CI=true). Peer code on no registry comes from $FPC_PEERS or ../shared/peers.
set(FPC_PEER_PYTHON ${PROJECT_SOURCE_DIR}/.venv/bin/python CACHE FILEPATH
    "python with requirements.txt installed (scripts/setup.sh makes it)")
function(fpc_peer_test name)
  add_test(NAME ${name} COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/peer_python.sh ${FPC_PEER_PYTHON} ${ARGN})
endfunction()

# Remote policies and fpc serve against openpi's client and server, OpenVLA's and CogACT's protocols.
fpc_peer_test(policy_protocol_test ${CMAKE_CURRENT_SOURCE_DIR}/policy_protocol_test.py $<TARGET_FILE:fpc>
              ${PROJECT_SOURCE_DIR})
set_tests_properties(policy_protocol_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900)

# The supervisor path for real VLMs against the official OpenAI Python SDK.
fpc_peer_test(openai_sdk_test ${CMAKE_CURRENT_SOURCE_DIR}/openai_sdk_test.py $<TARGET_FILE:fpc> ${PROJECT_SOURCE_DIR})
set_tests_properties(openai_sdk_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)

# LeRobot datasets: the real G1 dataset ($FPC_DATA or ../shared/data), PyAV and pyarrow as references.
fpc_peer_test(lerobot_test ${CMAKE_CURRENT_SOURCE_DIR}/lerobot_test.py $<TARGET_FILE:fpc> ${PROJECT_SOURCE_DIR})
set_tests_properties(lerobot_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)
# fpc's LeRobot output (sim record --format lerobot) loaded by the real lerobot library.
fpc_peer_test(lerobot_write_test ${CMAKE_CURRENT_SOURCE_DIR}/lerobot_write_test.py $<TARGET_FILE:fpc>
              ${PROJECT_SOURCE_DIR})
set_tests_properties(lerobot_write_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900)
# The LeRobot reader and writer under crafted datasets (issue 48): deep JSON, names and templates
# that climb out, HLS playlists as .mp4, lying sizes; each exit 1 naming the file and field.
fpc_peer_test(lerobot_attack_test ${CMAKE_CURRENT_SOURCE_DIR}/lerobot_attack_test.py $<TARGET_FILE:fpc>
              ${PROJECT_SOURCE_DIR})
set_tests_properties(lerobot_attack_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900)

# The same server from JavaScript: OpenAI's Node SDK (npm, tests/node/package.json).
find_program(FPC_NODE node)
if(FPC_NODE)
  add_test(NAME openai_node_test COMMAND ${FPC_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/node/openai_node_test.mjs $<TARGET_FILE:fpc>)
  set_tests_properties(openai_node_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
endif()

# The servers' limits and the clients' deadlines against hostile peers over real sockets.
add_test(NAME serve_limits_test COMMAND ${FPC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/serve_limits_test.py $<TARGET_FILE:fpc>)
set_tests_properties(serve_limits_test PROPERTIES TIMEOUT 600)

# Reliability round 2: an attacker on loopback against fpc serve, serve-supervisor, fpc eval's
# policy clients and eval merge, with the real peer code.
fpc_peer_test(attack_test ${CMAKE_CURRENT_SOURCE_DIR}/attack_test.py $<TARGET_FILE:fpc> ${PROJECT_SOURCE_DIR})
set_tests_properties(attack_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900)

# `import fpc` (pytest on .venv's python), against CogACT's ensembler and openpi's client.
fpc_peer_test(python_module_test -m pytest -q -rs -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python)
set_tests_properties(python_module_test PROPERTIES TIMEOUT 600 SKIP_RETURN_CODE 77
                     ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;FPC=$<TARGET_FILE:fpc>;FPC_BUILD=${PROJECT_BINARY_DIR}")

# fpc serve inside real LIBERO (PyPI, headless EGL), driven by openpi's own LIBERO harness, with the
# scripted expert's actions replayed by openpi's server: success through each fusion method.
fpc_peer_test(libero_harness_test ${CMAKE_CURRENT_SOURCE_DIR}/libero_harness_test.py $<TARGET_FILE:fpc> ${PROJECT_SOURCE_DIR})
set_tests_properties(libero_harness_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 2400
                     ENVIRONMENT "MUJOCO_GL=egl;PYOPENGL_PLATFORM=egl")

# fpc's own LIBERO sweep (python -m fpc.libero eval: fpc.Controller in LIBERO episodes, paired
# configurations), demos drawn fast, and the embedded policy trained on them (train policy --hdf5).
fpc_peer_test(libero_eval_test ${CMAKE_CURRENT_SOURCE_DIR}/libero_eval_test.py $<TARGET_FILE:fpc> ${PROJECT_BINARY_DIR})
set_tests_properties(libero_eval_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 1200
                     ENVIRONMENT "MUJOCO_GL=egl;PYOPENGL_PLATFORM=egl")

# The failure taxonomy of python -m fpc.libero eval on real LIBERO episodes: each class reached in real
# physics by the scripted expert or a variant of its plan, the records, results.md's table, old logs.
fpc_peer_test(libero_taxonomy_test ${CMAKE_CURRENT_SOURCE_DIR}/libero_taxonomy_test.py $<TARGET_FILE:fpc>
              ${PROJECT_BINARY_DIR})
set_tests_properties(libero_taxonomy_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900
                     ENVIRONMENT "MUJOCO_GL=egl;PYOPENGL_PLATFORM=egl")

# python -m fpc.libero on bad input (resume files, episode records, merge --out, a model directory,
# record --lerobot's target, arguments): one line and exit 1, nothing written, no user file removed.
fpc_peer_test(libero_bad_input_test ${CMAKE_CURRENT_SOURCE_DIR}/libero_bad_input_test.py $<TARGET_FILE:fpc>
              ${PROJECT_BINARY_DIR})
set_tests_properties(libero_bad_input_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600
                     ENVIRONMENT "MUJOCO_GL=egl;PYOPENGL_PLATFORM=egl")

# fpc in SIMPLER (SimplerEnv's WidowX tasks on SAPIEN 2.2.2, rendering on SwiftShader through fpc's
# Vulkan layer), on .venv-simpler's python (scripts/setup.sh --simpler; skipped without it, failing
# under CI=true): the layer, the stand-in table, one episode through fpc.Controller in SimplerEnv's loop.
set(FPC_SIMPLER_PYTHON ${PROJECT_SOURCE_DIR}/.venv-simpler/bin/python CACHE FILEPATH
    "python with requirements-simpler.txt installed (scripts/setup.sh --simpler makes it)")
add_test(NAME simpler_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/peer_python.sh ${FPC_SIMPLER_PYTHON}
         ${CMAKE_CURRENT_SOURCE_DIR}/simpler_test.py ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(simpler_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 1200)

# Every relative link and image in README.md and docs/ resolves inside the repository (files and
# #anchors); nothing points outside it (../shared).
add_test(NAME docs_links_test COMMAND ${FPC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/docs_links_test.py ${PROJECT_SOURCE_DIR})

# pip install . into a fresh venv (scikit-build-core), then import fpc, the installed fpc command and
# tests/python there. It builds the project again in build-pip-TAG/ (the compiler cache serves it).
add_test(NAME pip_install_test COMMAND ${FPC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/pip_install_test.py ${PROJECT_SOURCE_DIR})
set_tests_properties(pip_install_test PROPERTIES TIMEOUT 2400)
