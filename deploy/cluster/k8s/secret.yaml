# CURVE keys for net.curve_key_dir, one Secret per role, mounted at /etc/mcil/keys in that role's
# pods only (net/README.md "CURVE"): each holds every role's public key and its own role's secret,
# so a loader pod cannot subscribe to parameters or write into the dashboard, and an evaluator pod
# cannot feed the learner batches. a template: do not apply it as it is (the placeholders are not
# keys; every process would refuse them by name). make real keys and the four Secrets as
# deploy/cluster/README.md "CURVE" shows (`mcil net-keygen`, then `kubectl create secret` per role),
# or paste the files below (each one z85 line of 40 characters).
apiVersion: v1
kind: Secret
metadata:
  name: mcil-keys-learner
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: learner}
type: Opaque
stringData:
  learner.pub: "REPLACE with keys/learner.pub from mcil net-keygen"
  dashboard.pub: "REPLACE with keys/dashboard.pub from mcil net-keygen"
  loader.pub: "REPLACE with keys/loader.pub from mcil net-keygen"
  evaluator.pub: "REPLACE with keys/evaluator.pub from mcil net-keygen"
  learner.secret: "REPLACE with keys/learner.secret from mcil net-keygen"
---
apiVersion: v1
kind: Secret
metadata:
  name: mcil-keys-dashboard
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: dashboard}
type: Opaque
stringData:
  learner.pub: "REPLACE with keys/learner.pub from mcil net-keygen"
  dashboard.pub: "REPLACE with keys/dashboard.pub from mcil net-keygen"
  loader.pub: "REPLACE with keys/loader.pub from mcil net-keygen"
  evaluator.pub: "REPLACE with keys/evaluator.pub from mcil net-keygen"
  dashboard.secret: "REPLACE with keys/dashboard.secret from mcil net-keygen"
---
apiVersion: v1
kind: Secret
metadata:
  name: mcil-keys-loader
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: loader}
type: Opaque
stringData:
  learner.pub: "REPLACE with keys/learner.pub from mcil net-keygen"
  dashboard.pub: "REPLACE with keys/dashboard.pub from mcil net-keygen"
  loader.pub: "REPLACE with keys/loader.pub from mcil net-keygen"
  evaluator.pub: "REPLACE with keys/evaluator.pub from mcil net-keygen"
  loader.secret: "REPLACE with keys/loader.secret from mcil net-keygen"
---
apiVersion: v1
kind: Secret
metadata:
  name: mcil-keys-evaluator
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: evaluator}
type: Opaque
stringData:
  learner.pub: "REPLACE with keys/learner.pub from mcil net-keygen"
  dashboard.pub: "REPLACE with keys/dashboard.pub from mcil net-keygen"
  loader.pub: "REPLACE with keys/loader.pub from mcil net-keygen"
  evaluator.pub: "REPLACE with keys/evaluator.pub from mcil net-keygen"
  evaluator.secret: "REPLACE with keys/evaluator.secret from mcil net-keygen"
