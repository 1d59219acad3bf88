apiVersion: v1
kind: Service
metadata:
  name: quadmesh
  labels:
    app.kubernetes.io/name: quadmesh
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: quadmesh
  ports:
    - name: http
      port: 80
      targetPort: http
      protocol: TCP
