# live evaluators: each pod runs 16 evaluator processes that take the newest parameters from
# learner rank 0 (mcil-learner-0:5571), run Multi-18 and Chain-2/3/4 and stream results to the
# dashboard; results are appended to /shared/runs/paper/results.jsonl.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: mcil-eval
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: evaluator}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/component: evaluator}
  template:
    metadata:
      labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: evaluator}
    spec:
      containers:
        - name: eval
          image: registry.example.com/mcil:latest
          # --id: a number per pod (telemetry name); the pods split each round by claiming
          # episodes next to the one shared results file, so replicas > 1 share the work.
          command: [/bin/sh, -c]
          args:
            - |
              id="$(echo "$HOSTNAME" | cksum | cut -d' ' -f1)"
              exec mcil eval --live --evaluators 16 --id "$id" --config /etc/mcil/paper.pbtxt \
                --results /shared/runs/paper/results.jsonl --append \
                --set net.params_endpoint=tcp://mcil-learner-0:5571 \
                --set net.results_endpoint=tcp://mcil-dashboard:5573 \
                --set net.curve_key_dir=/etc/mcil/keys
          resources:
            requests: {cpu: "16", memory: 32Gi}
            limits: {cpu: "16", memory: 32Gi}
          volumeMounts:
            - {name: shared, mountPath: /shared}
            - {name: config, mountPath: /etc/mcil/paper.pbtxt, subPath: paper.pbtxt, readOnly: true}
            - {name: keys, mountPath: /etc/mcil/keys, readOnly: true}
      volumes:
        - name: shared
          persistentVolumeClaim: {claimName: mcil-shared}
        - name: config
          configMap: {name: mcil-config}
        - name: keys
          secret: {secretName: mcil-keys-evaluator, defaultMode: 0400}
