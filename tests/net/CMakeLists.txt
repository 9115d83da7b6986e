mcil_add_test(test_net_wire SOURCES wire_test.cc LIBS mcil_net TIMEOUT 60)
mcil_add_test(test_net_channel SOURCES channel_test.cc LIBS mcil_net TIMEOUT 120)
# has its own main(): it re-executes itself as the loader child processes.
mcil_add_test(test_net_process SOURCES process_test.cc LIBS mcil_net TIMEOUT 120)
