# reads the annotation file a run writes (replay/annotations.h).
mcil_add_test(test_deploy_run SOURCES run_test.cc LIBS mcil_replay)
add_dependencies(test_deploy_run mcil)
# deploy/cluster: Slurm scripts and Kubernetes manifests, checked offline (bash -n, shellcheck,
# YAML, a dry run with stub srun/scontrol/sbatch, every flag against `mcil <cmd> --help`).
add_test(NAME deploy_cluster_check COMMAND bash ${CMAKE_SOURCE_DIR}/deploy/cluster/check.sh)
# a "skip  ..." line (shellcheck missing, no binary for the flag check) marks the test Skipped, not Passed
set_tests_properties(deploy_cluster_check PROPERTIES ENVIRONMENT "MCIL_CHECK_BIN=${CMAKE_BINARY_DIR}/mcil"
                     SKIP_REGULAR_EXPRESSION "skip  (shellcheck|flag check)" TIMEOUT 300)
# bench/results/paper_tables.sh: shellcheck-clean, and its dry run lists all 22 cells and runs nothing
add_test(NAME paper_tables_dry_run
         COMMAND bash -c "set -euo pipefail; shellcheck bench/results/paper_tables.sh; out=$(bench/results/paper_tables.sh --dry-run); grep -q '^cell 22/22: ' <<<\"$out\"; grep -q 'nothing was run' <<<\"$out\""
         WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
