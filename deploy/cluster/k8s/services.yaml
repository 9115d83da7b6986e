# one Service per learner rank: rank r (MPIJob worker pod r) binds its batch socket on port
# 5570 + r; loaders connect to tcp://mcil-learner-<r>:<5570 + r>. rank 0 also serves the params
# publisher (5571) to evaluators. the selector is the worker pod's replica index, set by the
# mpi-operator. R = 8 here: keep it equal to the MPIJob's Worker replicas (check.sh checks).
---
apiVersion: v1
kind: Service
metadata:
  name: mcil-learner-0
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: learner}
spec:
  selector:
    app.kubernetes.io/component: learner-worker
    training.kubeflow.org/replica-index: "0"
  ports:
    - {name: batch, port: 5570, targetPort: 5570}
    - {name: params, port: 5571, targetPort: 5571}
---
apiVersion: v1
kind: Service
metadata:
  name: mcil-learner-1
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: learner}
spec:
  selector:
    app.kubernetes.io/component: learner-worker
    training.kubeflow.org/replica-index: "1"
  ports:
    - {name: batch, port: 5571, targetPort: 5571}
---
apiVersion: v1
kind: Service
metadata:
  name: mcil-learner-2
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: learner}
spec:
  selector:
    app.kubernetes.io/component: learner-worker
    training.kubeflow.org/replica-index: "2"
  ports:
    - {name: batch, port: 5572, targetPort: 5572}
---
apiVersion: v1
kind: Service
metadata:
  name: mcil-learner-3
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: learner}
spec:
  selector:
    app.kubernetes.io/component: learner-worker
    training.kubeflow.org/replica-index: "3"
  ports:
    - {name: batch, port: 5573, targetPort: 5573}
---
apiVersion: v1
kind: Service
metadata:
  name: mcil-learner-4
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: learner}
spec:
  selector:
    app.kubernetes.io/component: learner-worker
    training.kubeflow.org/replica-index: "4"
  ports:
    - {name: batch, port: 5574, targetPort: 5574}
---
apiVersion: v1
kind: Service
metadata:
  name: mcil-learner-5
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: learner}
spec:
  selector:
    app.kubernetes.io/component: learner-worker
    training.kubeflow.org/replica-index: "5"
  ports:
    - {name: batch, port: 5575, targetPort: 5575}
---
apiVersion: v1
kind: Service
metadata:
  name: mcil-learner-6
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: learner}
spec:
  selector:
    app.kubernetes.io/component: learner-worker
    training.kubeflow.org/replica-index: "6"
  ports:
    - {name: batch, port: 5576, targetPort: 5576}
---
apiVersion: v1
kind: Service
metadata:
  name: mcil-learner-7
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: learner}
spec:
  selector:
    app.kubernetes.io/component: learner-worker
    training.kubeflow.org/replica-index: "7"
  ports:
    - {name: batch, port: 5577, targetPort: 5577}
---
# the dashboard binds the metrics (5572) and results (5573) ports; the learner and the
# evaluators connect to it.
apiVersion: v1
kind: Service
metadata:
  name: mcil-dashboard
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: dashboard}
spec:
  selector:
    app.kubernetes.io/component: dashboard
  ports:
    - {name: metrics, port: 5572, targetPort: 5572}
    - {name: results, port: 5573, targetPort: 5573}
---
# governing (headless) service of the loader StatefulSet; loaders bind nothing.
apiVersion: v1
kind: Service
metadata:
  name: mcil-loader
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: loader}
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/component: loader
