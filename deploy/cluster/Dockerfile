# the mcil image for deploy/cluster/k8s (and any container runtime on Slurm): Debian 12, the
# packages of deploy/install-deps.sh, mcil built Release at /usr/local/bin/mcil, and sshd for the
# MPIJob's launcher-to-worker start. build from the repository root:
#   docker build -f deploy/cluster/Dockerfile -t <registry>/mcil:<tag> .
FROM debian:12
ENV DEBIAN_FRONTEND=noninteractive
COPY deploy/install-deps.sh /tmp/install-deps.sh
RUN apt-get update -q \
 && /tmp/install-deps.sh \
 && apt-get install -y -q --no-install-recommends openssh-server openssh-client ca-certificates \
 && mkdir -p /run/sshd \
 && rm -rf /var/lib/apt/lists/*
COPY . /src
RUN cmake -S /src -B /tmp/build -DCMAKE_BUILD_TYPE=Release >/dev/null \
 && cmake --build /tmp/build -j"$(nproc)" --target mcil \
 && install -m 0755 /tmp/build/mcil /usr/local/bin/mcil \
 && rm -rf /tmp/build \
 && mcil --help >/dev/null
WORKDIR /shared
CMD ["mcil", "--help"]
