mcil_add_test(test_net_wire SOURCES wire_test.cc LIBS mcil_net TIMEOUT 60)
mcil_add_test(test_net_channel SOURCES channel_test.cc LIBS mcil_net TIMEOUT 120)
# has its own main(): it re-executes itself as the loader child processes.
mcil_add_test(test_net_process SOURCES process_test.cc LIBS mcil_net TIMEOUT 120)
# bounded memory: size limits, credit on receipt, bounded tables, a flood (net/README.md "Limits").
mcil_add_test(test_net_limits SOURCES limits_test.cc LIBS mcil_net TIMEOUT 120)
# what a late dashboard gets: bounded downsampled histories, their messages and checks, the attach (net/history.h).
mcil_add_test(test_net_history SOURCES history_test.cc LIBS mcil_net TIMEOUT 120)
