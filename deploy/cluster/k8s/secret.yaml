# CURVE keys for net.curve_key_dir, mounted at /etc/mcil/keys in every pod. a template: do not
# apply it as it is (the placeholders are not keys; every process would refuse them by name).
# make real keys and the secret with:
#   mcil net-keygen --dir keys && kubectl create secret generic mcil-curve --from-file=keys/
# or paste the four files below (each one z85 line of 40 characters).
apiVersion: v1
kind: Secret
metadata:
  name: mcil-curve
  labels: {app.kubernetes.io/name: mcil}
type: Opaque
stringData:
  server.pub: "REPLACE with keys/server.pub from mcil net-keygen"
  server.secret: "REPLACE with keys/server.secret from mcil net-keygen"
  client.pub: "REPLACE with keys/client.pub from mcil net-keygen"
  client.secret: "REPLACE with keys/client.secret from mcil net-keygen"
