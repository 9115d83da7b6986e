# collect, then annotate (init containers run in order), onto the shared volume; run it to
# completion before the learner (README: kubectl wait --for=condition=complete job/mcil-prepare).
# a finished collection (marker file) or an existing annotation file is kept on reruns.
apiVersion: batch/v1
kind: Job
metadata:
  name: mcil-prepare
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: prepare}
spec:
  backoffLimit: 2
  template:
    metadata:
      labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: prepare}
    spec:
      restartPolicy: OnFailure
      initContainers:
        - name: collect
          image: registry.example.com/mcil:latest
          command: [/bin/sh, -c]
          args:
            - |
              set -e
              if [ -f /shared/data/play/.mcil-collect-done ]; then echo "play complete; skipping collect"; exit 0; fi
              mcil collect --config /etc/mcil/paper.pbtxt --out /shared/data/play --actors 32
              touch /shared/data/play/.mcil-collect-done
          resources:
            requests: {cpu: "32", memory: 64Gi}
          volumeMounts:
            - {name: shared, mountPath: /shared}
            - {name: config, mountPath: /etc/mcil/paper.pbtxt, subPath: paper.pbtxt, readOnly: true}
      containers:
        - name: annotate
          image: registry.example.com/mcil:latest
          command: [/bin/sh, -c]
          args:
            - |
              set -e
              if [ -s /shared/data/lang/annotations.bin ]; then echo "annotations exist; skipping annotate"; exit 0; fi
              mkdir -p /shared/data/lang /shared/runs/paper
              mcil annotate --config /etc/mcil/paper.pbtxt --play /shared/data/play --out /shared/data/lang/annotations.bin
          resources:
            requests: {cpu: "4", memory: 16Gi}
          volumeMounts:
            - {name: shared, mountPath: /shared}
            - {name: config, mountPath: /etc/mcil/paper.pbtxt, subPath: paper.pbtxt, readOnly: true}
      volumes:
        - name: shared
          persistentVolumeClaim: {claimName: mcil-shared}
        - name: config
          configMap: {name: mcil-config}
