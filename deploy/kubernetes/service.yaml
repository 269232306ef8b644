apiVersion: v1
kind: Service
metadata:
  name: tiptrack
  labels:
    app.kubernetes.io/name: tiptrack
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: tiptrack
  ports:
    - name: http
      port: 80
      targetPort: http
      protocol: TCP
