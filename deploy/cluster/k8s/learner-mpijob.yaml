# the learner: R = 8 data-parallel ranks (the paper's 8 accelerators), one per Worker pod, started
# by the launcher's mpirun over the operator's SSH (Kubeflow mpi-operator, kubeflow.org/v2beta1).
# every rank binds its batch socket on all of its pod's interfaces (tcp://*:5570 + rank) and
# rank 0 the params publisher (tcp://*:5571); Services in services.yaml give them stable names.
# the learner is CPU C++ today: each rank runs --threads 16 OpenMP threads; for accelerator
# nodes add e.g. nvidia.com/gpu: 1 to the worker's limits once the learner uses one.
# a lost rank fails the job (MPI is fail-stop); the operator restarts it (backoffLimit) and
# --resume continues from the newest good checkpoint on the shared volume.
apiVersion: kubeflow.org/v2beta1
kind: MPIJob
metadata:
  name: mcil-learner
  labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: learner}
spec:
  slotsPerWorker: 1
  mpiImplementation: OpenMPI
  launcherCreationPolicy: WaitForWorkersReady
  runPolicy:
    cleanPodPolicy: Running
    backoffLimit: 10
  mpiReplicaSpecs:
    Launcher:
      replicas: 1
      restartPolicy: OnFailure
      template:
        metadata:
          labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: learner-launcher}
        spec:
          containers:
            - name: launcher
              image: registry.example.com/mcil:latest
              env:
                - {name: OMPI_ALLOW_RUN_AS_ROOT, value: "1"}
                - {name: OMPI_ALLOW_RUN_AS_ROOT_CONFIRM, value: "1"}
              command: [mpirun]
              args:
                - -np
                - "8"
                - --bind-to
                - none
                - --map-by
                - slot
                - mcil
                - learn
                - --config
                - /etc/mcil/paper.pbtxt
                - --play
                - /shared/data/play
                - --annotations
                - /shared/data/lang/annotations.bin
                - --checkpoint-dir
                - /shared/runs/paper/ckpt
                - --resume
                - --threads
                - "16"
                - --loaders
                - "16"
                - --set
                - net.learner_ranks=8
                - --set
                - net.batch_endpoint=tcp://*:5570
                - --set
                - net.params_endpoint=tcp://*:5571
                - --set
                - net.metrics_endpoint=tcp://mcil-dashboard:5572
                - --set
                - net.curve_key_dir=/etc/mcil/keys
              resources:
                requests: {cpu: "1", memory: 1Gi}
    Worker:
      replicas: 8
      template:
        metadata:
          labels: {app.kubernetes.io/name: mcil, app.kubernetes.io/component: learner-worker}
        spec:
          containers:
            - name: worker
              image: registry.example.com/mcil:latest
              # the launcher starts the ranks through sshd (the operator mounts its SSH keys).
              command: [/usr/sbin/sshd, -De]
              ports:
                - {name: batch, containerPort: 5570}
                - {name: params, containerPort: 5571}
              resources:
                requests: {cpu: "16", memory: 64Gi}
                limits: {cpu: "16", memory: 64Gi}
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
              secret: {secretName: mcil-keys-learner, defaultMode: 0400}
