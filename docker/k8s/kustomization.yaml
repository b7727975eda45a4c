# kubectl apply -k docker/k8s
# secret.yaml holds placeholder tokens that oliviad refuses to start with: replace them
# first, or drop it from resources and create the Secret from a file (docker/README.md, Tokens).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - secret.yaml
  - pvc.yaml
  - deployment.yaml
  - service.yaml
