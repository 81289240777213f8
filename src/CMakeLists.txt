# One library per module; lower layers never link upper ones:
# core <- fusion/supervisor/data <- sim/learn/policy <- runtime <- eval/serve <- apps.
add_subdirectory(core)
add_subdirectory(fusion)
add_subdirectory(supervisor)
add_subdirectory(data)
add_subdirectory(sim)
add_subdirectory(learn)
add_subdirectory(policy)
add_subdirectory(runtime)
add_subdirectory(serve)
add_subdirectory(apps)
add_subdirectory(python)
add_subdirectory(simpler)
