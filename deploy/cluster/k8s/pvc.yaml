# shared storage for every mcil pod: play shards, annotations, checkpoints, results (/shared).
# needs a ReadWriteMany class (NFS, CephFS, a cloud file store); the paper config's pixel play
# (7 h at 30 Hz, 200x200 RGB) is ~90 GB, checkpoints ~0.1-0.3 GB each (3 kept).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: mcil-shared
  labels: {app.kubernetes.io/name: mcil}
spec:
  accessModes: [ReadWriteMany]
  # storageClassName: nfs-client   # set to an RWX class of your cluster
  resources:
    requests:
      storage: 500Gi
