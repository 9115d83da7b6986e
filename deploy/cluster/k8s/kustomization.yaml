# kubectl apply -k deploy/cluster/k8s  (after the Secret and the prepare Job; see README.md).
# set your image once here: kustomize edit set image registry.example.com/mcil=<your image>
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - pvc.yaml
  - configmap.yaml
  - services.yaml
  - dashboard.yaml
  - learner-mpijob.yaml
  - loaders.yaml
  - evaluators.yaml
images:
  - name: registry.example.com/mcil
    newName: registry.example.com/mcil
    newTag: latest
