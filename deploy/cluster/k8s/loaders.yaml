# loaders: 16 processes streaming relabeled play + language batches to the learner ranks. a
# StatefulSet (not a Deployment) so that each pod has a stable ordinal k = its loader id, kept
# across restarts. loader k feeds learner rank r = k mod R only (net.learner_ranks=1, the rank's
# Service as its endpoint): the config names one base host for all rank endpoints, and here
# each rank has its own Service name. keep MCIL_LEARNER_RANKS equal to the MPIJob's Worker
# replicas and replicas >= R, so every rank has a loader (check.sh checks).
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: mcil-loader
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: loader}
spec:
  serviceName: mcil-loader
  replicas: 16
  podManagementPolicy: Parallel
  selector:
    matchLabels: {app.kubernetes.io/component: loader}
  template:
    metadata:
      labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: loader}
    spec:
      containers:
        - name: loader
          image: registry.example.com/mcil:latest
          env:
            - {name: MCIL_LEARNER_RANKS, value: "8"}
          command: [/bin/sh, -c]
          args:
            - |
              k="${HOSTNAME##*-}"
              r=$((k % MCIL_LEARNER_RANKS))
              exec mcil loader --loader-id "$k" --config /etc/mcil/paper.pbtxt \
                --set replay.play_dir=/shared/data/play \
                --set replay.annotations=/shared/data/lang/annotations.bin \
                --set net.curve_key_dir=/etc/mcil/keys \
                --set net.learner_ranks=1 \
                --set "net.batch_endpoint=tcp://mcil-learner-$r:$((5570 + r))"
          resources:
            requests: {cpu: "4", memory: 16Gi}
            limits: {cpu: "4", memory: 16Gi}
          volumeMounts:
            - {name: shared, mountPath: /shared, readOnly: true}
            - {name: config, mountPath: /etc/mcil/paper.pbtxt, subPath: paper.pbtxt, readOnly: true}
            - {name: keys, mountPath: /etc/mcil/keys, readOnly: true}
      volumes:
        - name: shared
          persistentVolumeClaim: {claimName: mcil-shared}
        - name: config
          configMap: {name: mcil-config}
        - name: keys
          secret: {secretName: mcil-keys-loader, defaultMode: 0400}
