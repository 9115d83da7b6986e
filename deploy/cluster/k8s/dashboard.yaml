# the dashboard: binds the metrics and results ports (Service mcil-dashboard). it has a tty, so
# `kubectl attach -it deploy/mcil-dashboard` shows the live view; `kubectl logs` the plain lines.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: mcil-dashboard
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: dashboard}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/component: dashboard}
  template:
    metadata:
      labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: dashboard}
    spec:
      containers:
        - name: dashboard
          image: registry.example.com/mcil:latest
          tty: true
          stdin: true
          command: [mcil]
          args:
            - dashboard
            - --config
            - /etc/mcil/paper.pbtxt
            - --set
            - net.metrics_endpoint=tcp://*:5572
            - --set
            - net.results_endpoint=tcp://*:5573
            - --set
            - net.curve_key_dir=/etc/mcil/keys
          ports:
            - {name: metrics, containerPort: 5572}
            - {name: results, containerPort: 5573}
          resources:
            requests: {cpu: "1", memory: 1Gi}
          volumeMounts:
            - {name: config, mountPath: /etc/mcil/paper.pbtxt, subPath: paper.pbtxt, readOnly: true}
            - {name: keys, mountPath: /etc/mcil/keys, readOnly: true}
      volumes:
        - name: config
          configMap: {name: mcil-config}
        - name: keys
          secret: {secretName: mcil-keys-dashboard, defaultMode: 0400}
