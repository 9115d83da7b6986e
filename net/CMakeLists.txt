# the message layer between mcil processes: wire format, batch transport with credit flow
# control, params publisher, metrics/results, health (net/README.md).
add_library(mcil_net STATIC wire.cc health.cc batch_channel.cc params.cc telemetry.cc history.cc curve.cc synthetic.cc cli.cc)
target_link_libraries(mcil_net PUBLIC mcil_proto mcil_common PkgConfig::ZMQ Threads::Threads)
