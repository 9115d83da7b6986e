# reads the annotation file a run writes (replay/annotations.h).
mcil_add_test(test_deploy_run SOURCES run_test.cc LIBS mcil_replay)
add_dependencies(test_deploy_run mcil)
# deploy/cluster: Slurm scripts and Kubernetes manifests, checked offline (bash -n, shellcheck,
# YAML, a dry run with stub srun/scontrol/sbatch, every flag against `mcil <cmd> --help`).
add_test(NAME deploy_cluster_check COMMAND bash ${CMAKE_SOURCE_DIR}/deploy/cluster/check.sh)
# a "skip  ..." line (shellcheck missing, no binary for the flag check) marks the test Skipped, not Passed
set_tests_properties(deploy_cluster_check PROPERTIES ENVIRONMENT "MCIL_CHECK_BIN=${CMAKE_BINARY_DIR}/mcil"
                     SKIP_REGULAR_EXPRESSION "skip  (shellcheck|flag check)" TIMEOUT 300)
